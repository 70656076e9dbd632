"""Scenes: what is simulated, and which physics it needs."""
