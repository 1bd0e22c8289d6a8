"""Speed benchmarks (run as scripts: python benchmarks/<name>.py); not part of the installed package."""
