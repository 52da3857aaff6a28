CDF this is not netcdf4
