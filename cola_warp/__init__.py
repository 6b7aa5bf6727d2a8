"""cola_warp: COLA collaborative carrying on MuJoCo Warp."""

__version__ = "0.1.0"
