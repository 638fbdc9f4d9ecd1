"""rg_hand_io"""
