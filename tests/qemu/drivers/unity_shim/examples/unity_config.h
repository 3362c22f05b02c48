/* Unity config: Debian cjson vendors Unity with an include of ../examples/unity_config.h;
 * -Itests/qemu/drivers/unity_shim/include makes it resolve here. Defaults are fine. */
