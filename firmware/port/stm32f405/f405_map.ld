/* STM32F405xG flash and RAM map (1 MiB flash, 128 KiB SRAM1+SRAM2).
 * Shared by the boot stub and both application slots; see docs/target.md.
 *
 *  sector  address     size   use
 *  0-1     0x08000000  32K    bootloader (boot stub here: picks a slot, jumps)
 *  2-3     0x08008000  32K    parameter store, two 16K banks (NVM offset 0x8000)
 *  4       0x08010000  64K    boot control: slot selection / update state
 *  5-7     0x08020000  384K   application slot A
 *  8-10    0x08080000  384K   application slot B
 *  11      0x080E0000  128K   reserved (fault log)
 *
 *  0x20000000  256 B   boot shared block (NOLOAD; survives a software reset)
 *  0x20000100  ~128K   application .data/.bss/heap-less, stack at the top
 * The 64K CCM at 0x10000000 is left unused (QEMU does not map it). */
TGT_FLASH_BASE    = 0x08000000;
TGT_BOOT_ORIGIN   = 0x08000000;  TGT_BOOT_SIZE   = 32K;
TGT_PARAM_ORIGIN  = 0x08008000;  TGT_PARAM_SIZE  = 32K;
TGT_BCTL_ORIGIN   = 0x08010000;  TGT_BCTL_SIZE   = 64K;
TGT_SLOTA_ORIGIN  = 0x08020000;  TGT_SLOT_SIZE   = 384K;
TGT_SLOTB_ORIGIN  = 0x08080000;
TGT_RESV_ORIGIN   = 0x080E0000;
TGT_RAM_ORIGIN    = 0x20000000;  TGT_RAM_SIZE    = 128K;
TGT_BOOTSHARED    = 0x20000000;  TGT_BOOTSHARED_SIZE = 256;
