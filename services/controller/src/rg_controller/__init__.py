"""rg_controller"""
