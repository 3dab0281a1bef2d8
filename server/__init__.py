"""The grasp server: FastAPI app over adqn.inference (settings, schemas, routes, deps)."""
