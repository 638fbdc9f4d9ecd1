"""Shared helpers of the sim tests."""
