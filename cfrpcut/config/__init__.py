"""Case configuration: the pydantic schema (`case.py`) and YAML loading with overrides
and one-line errors (`loading.py`). docs/config.md documents every field."""

from cfrpcut.config.case import SCHEMA_VERSION, Case, default_case
from cfrpcut.config.loading import (
    ConfigError,
    apply_overrides,
    case_to_yaml,
    format_validation_error,
    load_case,
    load_case_text,
    parse_set_options,
    parse_yaml_text,
    read_yaml_file,
    validate_case,
)

__all__ = [
    "SCHEMA_VERSION", "Case", "default_case", "ConfigError", "apply_overrides", "case_to_yaml",
    "format_validation_error", "load_case", "load_case_text", "parse_set_options",
    "parse_yaml_text", "read_yaml_file", "validate_case",
]
