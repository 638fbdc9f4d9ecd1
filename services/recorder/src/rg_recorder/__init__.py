"""rg_recorder"""
