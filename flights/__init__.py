"""Flight campaigns: trial definitions (YAML), the campaign runner, metrics and reports."""
