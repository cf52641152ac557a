this is a text file, not netCDF
