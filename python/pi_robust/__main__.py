"""``python -m pi_robust --cmakedir | --includes | --version``: where a C++ build finds the package
(as ``python -m pybind11 --cmakedir`` does for pybind11)."""

import argparse
import sys

from . import __version__, get_cmake_dir, get_include


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m pi_robust", description=__doc__)
    group = parser.add_mutually_exclusive_group(required=True)
    group.add_argument("--cmakedir", action="store_true", help="directory of pi_robustConfig.cmake")
    group.add_argument("--includes", action="store_true", help="compiler flag for the C++ headers")
    group.add_argument("--version", action="store_true", help="the installed version")
    argv = sys.argv[1:] if argv is None else list(argv)
    if not argv:  # the help, not only "one of the arguments ... is required"
        parser.print_help(sys.stderr)
        return 2
    args = parser.parse_args(argv)
    if args.cmakedir:
        print(get_cmake_dir())
    elif args.includes:
        print(f"-I{get_include()}")
    else:
        print(__version__)
    return 0


if __name__ == "__main__":
    sys.exit(main())
