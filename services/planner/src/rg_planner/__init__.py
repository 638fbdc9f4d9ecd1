"""rg_planner"""
