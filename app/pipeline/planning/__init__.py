"""Planning: coverage planners, A*, route repair, the replan choice, the keep-clear adapters."""
