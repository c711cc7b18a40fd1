"""tradedctl.perception"""
