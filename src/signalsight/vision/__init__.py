"""signalsight.vision"""
