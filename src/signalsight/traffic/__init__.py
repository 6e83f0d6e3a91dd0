"""signalsight.traffic"""
