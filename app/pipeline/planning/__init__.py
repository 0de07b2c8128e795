"""Coverage planner internals; the public interface is `app.pipeline.planner`."""
