"""``python -m traction``: the same as the ``traction`` command."""

from .cli import main

if __name__ == "__main__":
    main()
