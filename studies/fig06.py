"""Fig. 6 of the paper: python studies/fig06.py [--quick] [--out DIR]."""

from rotorjax._reproduce import study_main

if __name__ == "__main__":
    study_main("6")
