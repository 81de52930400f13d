"""`python -m studies [FIGURE ...] [--quick] [--out DIR]`: run the named figures (default all)."""

from ._common import main

if __name__ == "__main__":
    main()
