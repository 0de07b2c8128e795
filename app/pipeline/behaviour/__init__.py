"""Behaviour: the behaviour library, coverage and recovery trees, blackboard keys, the executor."""
