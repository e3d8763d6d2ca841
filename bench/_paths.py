"""What the bench scripts set up before their imports: the checkout and bench/ on ``sys.path``
(they run from anywhere), and the text encoder read offline."""
import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
for _p in (ROOT, HERE):
    if _p not in sys.path:
        sys.path.insert(0, _p)
os.environ.setdefault("HF_HUB_OFFLINE", "1")
