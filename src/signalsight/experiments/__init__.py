"""signalsight.experiments"""
