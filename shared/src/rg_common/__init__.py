"""rg_common"""
