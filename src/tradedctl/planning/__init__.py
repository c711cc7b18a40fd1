"""tradedctl.planning"""
