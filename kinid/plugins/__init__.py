"""The plugin system: one plugin manager, the registries it fills, what each kind must provide."""
