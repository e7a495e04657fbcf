"""Hydra configs of bapp-run, shipped inside the wheel as the package ``bapp.conf``.

The YAML files live in the repository's top-level ``conf/`` directory; ``pyproject.toml`` maps
the package ``bapp.conf`` onto it, so ``@hydra.main(config_path="pkg://bapp.conf")`` finds them
from any working directory, editable install or not.
"""
