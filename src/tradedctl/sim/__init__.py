"""tradedctl.sim"""
