"""One router per resource: grasps, model, operations (health and metrics)."""
