"""Planning: the report's loss, sampling and planner, neck goals, route and stance planning."""
