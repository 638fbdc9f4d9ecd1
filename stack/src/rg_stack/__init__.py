"""rg_stack"""
