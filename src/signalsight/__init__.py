"""signalsight: traffic-camera images to traffic-signal timings."""

__version__ = "0.1.0"
__all__ = ["__version__"]
