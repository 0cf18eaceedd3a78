"""Controllers that run inside the simulator (controller protocol of docs/interfaces.md)."""
