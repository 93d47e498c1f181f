"""`python -m conro_mj.cli`: the `conro-mj` console script."""

from conro_mj.cli import console

if __name__ == "__main__":
    console()
