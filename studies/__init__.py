"""The paper's figures (Figs. 6 and 8–15) and the sensitivity maps as rerunnable studies.

One module per figure; each has `figure(out, quick=False) -> dict`, which writes `figNN*.png`
and its data (`.nc` or `.json`) to the folder `out` and returns the numbers REPRODUCTION.md
quotes. Run them from the repository root:

    python -m studies fig09 fig10 [--quick] [--out DIR]   # the named figures; none: all
    python -m studies.fig09 [--quick] [--out DIR]          # one figure

Both write `summary.json` (`summary_quick.json` with `--quick`) next to the figures; the
default folder is `studies/out`.
"""
