"""Tests of the sim service (rg_sim)."""
