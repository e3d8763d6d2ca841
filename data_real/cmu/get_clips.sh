#!/bin/sh
# Download the CMU clips listed in clips.csv next to this script (needs internet).
# ASF/AMC from CMU's site, BVH from the una-dinosauria/cmu-mocap GitHub repository.
set -e
cd "$(dirname "$0")"
CMU=http://mocap.cs.cmu.edu/subjects
BVH=https://raw.githubusercontent.com/una-dinosauria/cmu-mocap/master
curl -fLO "$CMU/02/02.asf"
for c in 02_01 02_02 02_03; do curl -fLO "$CMU/02/$c.amc"; done
for p in 016/16_57 016/16_34 016/16_27 016/16_41 016/16_43 016/16_23 007/07_07 009/09_01; do
  curl -fLO "$BVH/$p.bvh"
done
