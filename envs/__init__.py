"""PettingZoo environments over the cosearch domain model."""
