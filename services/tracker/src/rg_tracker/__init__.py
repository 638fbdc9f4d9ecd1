"""rg_tracker"""
