"""The planner's parts: settings, the problem built from a request, the two stages of Algorithm 1,
best-of-N selection with the result, and long goals (:class:`gmd_ros.planner.Planner` composes them)."""
