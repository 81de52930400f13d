"""Fig. 13 of the paper: python studies/fig13.py [--quick] [--out DIR]."""

from rotorjax._reproduce import study_main

if __name__ == "__main__":
    study_main("13")
