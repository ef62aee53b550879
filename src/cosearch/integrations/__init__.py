"""Entry points for other RL libraries (each in its own extra); see docs/integrations.md."""
