"""rg_sim"""
