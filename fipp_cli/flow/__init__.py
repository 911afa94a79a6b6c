"""Flow fields: grid geometry, the Active-Langevin and baseline models, extraction."""
