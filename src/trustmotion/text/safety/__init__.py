"""Prompt safety engine (SafeMoEngine without an LLM): classify, rewrite, split corpora."""
