"""signalsight.control"""
