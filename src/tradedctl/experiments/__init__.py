"""tradedctl.experiments"""
