"""Entry points for other RL libraries (each in its own extra); see the README's
"Other RL libraries" section."""
