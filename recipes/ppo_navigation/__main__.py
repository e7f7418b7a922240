"""``python -m recipes.ppo_navigation [preset=...] [key=value ...]``: train, evaluate, plot."""

from .train import cli

if __name__ == "__main__":
    cli()
