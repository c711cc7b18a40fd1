"""The shared models of the world: object catalogue, workspace, camera, Baxter."""
