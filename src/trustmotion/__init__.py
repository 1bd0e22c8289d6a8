"""trustmotion: trustworthy text-to-motion generation."""

__version__ = "0.1.0"
