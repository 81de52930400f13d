"""Sensitivity maps: python studies/sensitivity_maps.py [--quick] [--out DIR]."""

import argparse
import json

from rotorjax._reproduce import sensitivity_maps

if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=sensitivity_maps.__doc__)
    parser.add_argument("--quick", action="store_true", help="2 x 2 maps")
    parser.add_argument("--out", default="studies/out", help="folder for the PNG and data")
    args = parser.parse_args()
    print(json.dumps(sensitivity_maps(args.out, quick=args.quick), indent=1))
