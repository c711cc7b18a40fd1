"""tradedctl.intent"""
