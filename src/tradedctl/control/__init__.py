"""tradedctl.control"""
